# Only the actors reach the learner's port (kubelet probes come from the node and are not
# subject to this policy on common CNIs); learner ranks reach each other on every port (the
# rendezvous, then Gloo's connections on ephemeral ports); the metrics port is open to scrapers
# in any namespace. Has effect only where the CNI enforces NetworkPolicy.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: cotrain-learner
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: cotrain-learner
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: cotrain-actor
      ports:
        - port: 50051
          protocol: TCP
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: cotrain-learner
    - from:
        - namespaceSelector: {}
      ports:
        - port: 9100
          protocol: TCP
