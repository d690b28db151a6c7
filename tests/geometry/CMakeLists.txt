granevo_add_tests(geometry
  SOURCES test_build.cpp test_deconstruct.cpp test_descriptors.cpp test_objectives.cpp test_mesh.cpp test_relax.cpp
  LIBS granevo::geometry)
