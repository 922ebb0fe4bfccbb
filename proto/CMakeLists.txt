# proto/: the wire protocol, cotrain.v1 (the service issue).
