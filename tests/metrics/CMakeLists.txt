# common/util: Prometheus metrics through prometheus-cpp (metrics_exporter.h: counters from totals,
# info metrics, the process metrics, the server over real sockets on 127.0.0.1), whole-file atomic
# writes (atomic_file.h) and thread CPU affinity (cpu_affinity.h).
cotrain_test(metrics_test SOURCES metrics_exporter_test.cc atomic_file_test.cc cpu_affinity_test.cc
             LIBS cotrain_util cotrain_metrics)
# learner/metrics.h: LearnerMetrics, the learner's metrics from the metrics rows (types, labels,
# the NaN rule).
cotrain_test(learner_metrics_test SOURCES learner_metrics_test.cc LIBS cotrain_learner)
target_precompile_headers(learner_metrics_test REUSE_FROM cotrain_nn)
