# The actors: replicas = the number of actors (kubectl -n cotrain scale deployment/cotrain-actor
# --replicas=N). actor-entrypoint.sh derives each replica's --seed from its pod name (POD_NAME,
# downward API) and passes --name, so replicas sample different episodes and the learner's logs
# name them. Actors reconnect by themselves when the learner restarts.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: cotrain-actor
  labels:
    app.kubernetes.io/name: cotrain-actor
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: cotrain-actor
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 25%
      maxSurge: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: cotrain-actor
    spec:
      terminationGracePeriodSeconds: 30
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: actor
          image: cotrain
          imagePullPolicy: IfNotPresent
          command: ["/usr/local/bin/actor-entrypoint.sh"]
          args:
            - --learner
            - cotrain-learner:50051
            - --envs
            - "8"
            - --threads
            - "1"
            # TLS and the shared token (docs/service.md, "Security").
            - --tls-ca
            - /etc/cotrain/ca/ca.crt
            - --token-file
            - /etc/cotrain/token/token
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: COTRAIN_SEED_BASE   # change to draw a fresh set of actor seeds
              value: "0"
          resources:              # one LibTorch thread per actor: one core
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: ca
              mountPath: /etc/cotrain/ca
              readOnly: true
            - name: token
              mountPath: /etc/cotrain/token
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: ca
          secret:
            secretName: cotrain-ca
            defaultMode: 0440
        - name: token
          secret:
            secretName: cotrain-token
            defaultMode: 0440
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
