# The actors: replicas = the number of actors (kubectl -n cotrain scale deployment/cotrain-actor
# --replicas=N). actor-entrypoint.sh derives each replica's --seed from its pod name (POD_NAME,
# downward API) and passes --name, so replicas sample different episodes and the learner's logs
# name them. Actors reconnect by themselves when the learner restarts. With N learner ranks set
# COTRAIN_LEARNER_RANKS to N (the learner StatefulSet's replicas): every actor then knows every
# rank's address, feeds one (by a hash of its name) and moves to the next when that one is gone.
# Each actor serves Prometheus metrics on :9100 (annotated for scraping).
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
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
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
            - --envs
            - "8"
            - --threads
            - "1"
            # TLS and the shared token (docs/service.md, "Security").
            - --tls-ca
            - /etc/cotrain/ca/ca.crt
            - --token-file
            - /etc/cotrain/token/token
            - --metrics-addr
            - 0.0.0.0:9100
          ports:
            - name: metrics
              containerPort: 9100
              protocol: TCP
          env:
            # The learner (one rank): its Service. With COTRAIN_LEARNER_RANKS > 1 the entrypoint
            # lists cotrain-learner-R.cotrain-learner-headless:50051 for every rank R instead.
            - name: COTRAIN_LEARNER
              value: cotrain-learner:50051
            - name: COTRAIN_LEARNER_RANKS   # = the learner StatefulSet's replicas
              value: "1"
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
