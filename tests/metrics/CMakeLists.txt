# common/util: the Prometheus text exposition (metrics_exporter.h: rendering, concurrency, and the
# HTTP server over real sockets on 127.0.0.1), whole-file atomic writes (atomic_file.h) and thread
# CPU affinity (cpu_affinity.h).
cotrain_test(metrics_test SOURCES metrics_exporter_test.cc atomic_file_test.cc cpu_affinity_test.cc
             LIBS cotrain_util)
