granevo_add_module(geometry
  SOURCES blueprint.cpp cluster.cpp descriptors.cpp objectives.cpp shapes.cpp rigid_body.cpp mesh.cpp relax.cpp
  PUBLIC_DEPS Eigen3::Eigen)
