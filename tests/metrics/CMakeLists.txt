# The Prometheus text exposition (common/util/metrics_exporter.h): rendering, concurrency, and the
# HTTP server over real sockets on 127.0.0.1.
cotrain_test(metrics_test SOURCES metrics_exporter_test.cc LIBS cotrain_util)
