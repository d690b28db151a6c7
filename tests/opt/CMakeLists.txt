granevo_add_tests(opt
  SOURCES test_rng.cpp test_options.cpp test_cmaes.cpp test_restarts.cpp test_noise.cpp test_resume.cpp
          test_baselines.cpp test_clusters.cpp test_bench_cli.cpp test_selection.cpp
  LIBS granevo::opt)
