# Python tests of scripts/explain.py (saliency and decision tree of exported policies).
# Debian's python3-torch, python3-sklearn, python3-matplotlib, python3-numpy; no build products needed.
add_test(NAME explain_tests
         COMMAND /usr/bin/python3 -m unittest discover -s tests/explain -p "test_*.py" -t tests/explain
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(explain_tests PROPERTIES TIMEOUT 300 ENVIRONMENT "MPLBACKEND=Agg;OMP_NUM_THREADS=1"
                     RESOURCE_LOCK cpu)
