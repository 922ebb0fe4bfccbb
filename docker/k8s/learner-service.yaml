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
# Governing (headless) Service of the StatefulSet: gives the pod the stable name
# cotrain-learner-0.cotrain-learner-headless.
apiVersion: v1
kind: Service
metadata:
  name: cotrain-learner-headless
  labels:
    app.kubernetes.io/name: cotrain-learner
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: cotrain-learner
  ports:
    - name: grpc
      port: 50051
      targetPort: 50051
      protocol: TCP
