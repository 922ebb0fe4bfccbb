# The learner: exactly one replica (a StatefulSet never runs two pods of one identity at once, so
# two learners never write the same run directory). Its run directory (checkpoints, metrics.csv,
# export/) is the PersistentVolumeClaim run-cotrain-learner-0, kept when the pod or the StatefulSet
# goes away; learner-entrypoint.sh adds --resume when it holds a complete checkpoint.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: cotrain-learner
  labels:
    app.kubernetes.io/name: cotrain-learner
spec:
  replicas: 1
  serviceName: cotrain-learner-headless
  podManagementPolicy: OrderedReady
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
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: health
              containerPort: 8081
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
