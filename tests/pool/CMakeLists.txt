# The opponent pool (learner/opponent_pool.h) and its wiring into Sampler and CoTrainer.
cotrain_test(pool_test COMPUTE SOURCES opponent_pool_test.cc pool_training_test.cc
             LIBS cotrain_learner cotrain_sampler)
target_precompile_headers(pool_test REUSE_FROM cotrain_nn)
# The exploitability table of docs/robustness.md (scripts/robustness_table.py) and the transfer
# of best responses between runs (scripts/exploit_transfer.py).
add_test(NAME pool_robustness_table
         COMMAND /usr/bin/python3 -m unittest discover -s tests/pool -p "test_*.py" -v
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(pool_robustness_table PROPERTIES RESOURCE_LOCK cpu)
