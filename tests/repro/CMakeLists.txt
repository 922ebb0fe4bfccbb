# tests/repro: evaluation during training (PeriodicEvaluator) and the reproduction pipeline
# (scripts/reproduce.sh, scripts/repro_*.py, scripts/plot_*.py), the sweep tool and its Kubernetes Job,
# and the scripted targets (scripts/scripted_targets.py).
cotrain_test(periodic_eval_test COMPUTE SOURCES periodic_evaluator_test.cc LIBS cotrain_periodic_eval)
target_precompile_headers(periodic_eval_test REUSE_FROM cotrain_nn)

# Python: aggregation against hand-computed values, plots headless, the whole pipeline on a tiny
# budget with `cotrain train-local` and with the service (scripts/train.sh: learner + actor).
add_test(NAME repro_pipeline
         COMMAND /usr/bin/python3 -m unittest discover -s tests/repro -p "test_*.py" -v
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(repro_pipeline PROPERTIES
                     ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin;MPLBACKEND=Agg"
                     TIMEOUT 480 RESOURCE_LOCK cpu)
# The pipeline test runs the cotrain binary.
add_dependencies(periodic_eval_test cotrain)
