# The learner: one replica per learner rank (a StatefulSet never runs two pods of one identity at
# once, so two learners never write the same run directory). Rank 0's run directory (checkpoints,
# metrics.csv, export/) is the PersistentVolumeClaim run-cotrain-learner-0, kept when the pod or the
# StatefulSet goes away; learner-entrypoint.sh adds --resume when it holds a complete checkpoint.
# N data-parallel ranks (docs/cluster.md, "Learner ranks"): set replicas and COTRAIN_WORLD_SIZE
# to N together (and the actors' COTRAIN_LEARNER_RANKS); pod cotrain-learner-R is rank R, and the
# ranks meet at rank 0's stable name on the headless Service. Pods start in parallel: rank 0 is
# not Ready until every rank has joined. Every rank serves Prometheus metrics on :9100.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: cotrain-learner
  labels:
    app.kubernetes.io/name: cotrain-learner
spec:
  replicas: 1
  serviceName: cotrain-learner-headless
  podManagementPolicy: Parallel   # ranks wait for each other before they are Ready
  persistentVolumeClaimRetentionPolicy:
    whenDeleted: Retain
    whenScaled: Retain
  selector:
    matchLabels:
      app.kubernetes.io/name: cotrain-learner
  template:
    metadata:
      labels:
        app.kubernetes.io/name: cotrain-learner
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM makes the learner write a checkpoint before it exits: give it time.
      terminationGracePeriodSeconds: 120
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: learner
          image: cotrain
          imagePullPolicy: IfNotPresent
          command: ["/usr/local/bin/learner-entrypoint.sh"]
          args:
            - --config
            - /etc/cotrain/config/cotrain.yaml
            - --listen
            - 0.0.0.0:50051
            - --run-dir
            - /var/lib/cotrain/run
            # TLS and the shared token (docs/service.md, "Security").
            - --tls-cert
            - /etc/cotrain/tls/tls.crt
            - --tls-key
            - /etc/cotrain/tls/tls.key
            - --token-file
            - /etc/cotrain/token/token
            # grpc.health.v1 only, plaintext and without the token, for the kubelet's probes.
            - --health-addr
            - 0.0.0.0:8081
            # Prometheus metrics (plaintext HTTP, read-only figures of the run).
            - --metrics-addr
            - 0.0.0.0:9100
          env:
            - name: COTRAIN_WORLD_SIZE   # learner ranks: = replicas
              value: "1"
            - name: POD_NAME             # cotrain-learner-R: rank R
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: POD_IP               # where the other ranks reach this one (--group-host)
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: health
              containerPort: 8081
              protocol: TCP
            - name: rendezvous           # rank 0 serves the ranks' rendezvous here
              containerPort: 29400
              protocol: TCP
            - name: metrics
              containerPort: 9100
              protocol: TCP
          # The kubelet's gRPC probe speaks neither TLS nor tokens: it checks the plaintext
          # health-only port (--health-addr), which serves grpc.health.v1 and nothing else.
          startupProbe:           # loading a checkpoint on --resume may take a while
            grpc:
              port: 8081
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 8081
              service: cotrain.v1.Learner
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            grpc:
              port: 8081
            periodSeconds: 20
            timeoutSeconds: 10
            failureThreshold: 6
          resources:              # initial values; size them with docs/cluster.md
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "4"
              memory: 6Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: run
              mountPath: /var/lib/cotrain/run
            - name: config
              mountPath: /etc/cotrain/config
              readOnly: true
            - name: tls
              mountPath: /etc/cotrain/tls
              readOnly: true
            - name: token
              mountPath: /etc/cotrain/token
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: config
          configMap:
            name: cotrain-config
        - name: tls
          secret:
            secretName: cotrain-learner-tls
            defaultMode: 0440
        - name: token
          secret:
            secretName: cotrain-token
            defaultMode: 0440
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
  volumeClaimTemplates:
    - metadata:
        name: run
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
