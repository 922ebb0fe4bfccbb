# Only the actors reach the learner's port (kubelet probes come from the node and are not
# subject to this policy on common CNIs). Has effect only where the CNI enforces NetworkPolicy.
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
