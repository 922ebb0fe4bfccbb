# The learner's gRPC port: actors dial cotrain-learner:50051. The certificate must name
# cotrain-learner (and cotrain-learner.cotrain.svc[.cluster.local]).
apiVersion: v1
kind: Service
metadata:
  name: cotrain-learner
  labels:
    app.kubernetes.io/name: cotrain-learner
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: cotrain-learner
  ports:
    - name: grpc
      port: 50051
      targetPort: 50051
      protocol: TCP
      appProtocol: grpc
---
# Governing (headless) Service of the StatefulSet: gives each pod the stable name
# cotrain-learner-R.cotrain-learner-headless: the learner ranks' rendezvous (rank 0, port 29400) and
# the actors' per-rank addresses. Not-ready pods are published too, since a rank becomes Ready
# only after the ranks have met.
apiVersion: v1
kind: Service
metadata:
  name: cotrain-learner-headless
  labels:
    app.kubernetes.io/name: cotrain-learner
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: cotrain-learner
  ports:
    - name: grpc
      port: 50051
      targetPort: 50051
      protocol: TCP
    - name: rendezvous
      port: 29400
      targetPort: 29400
      protocol: TCP
