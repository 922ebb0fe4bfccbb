# Not part of the kustomization: a one-off pod that mounts the learner's run directory (scale the
# learner to 0 first: the volume is ReadWriteOnce), exports the latest complete checkpoint as
# TorchScript into RUN_DIR/export-manual/ and waits so the files can be copied out:
#   kubectl -n cotrain scale statefulset/cotrain-learner --replicas=0
#   kubectl -n cotrain apply -f docker/k8s/tools/export-pod.yaml
#   kubectl -n cotrain wait --for=condition=Ready pod/cotrain-export
#   kubectl -n cotrain cp cotrain-export:/var/lib/cotrain/run/export-manual ./export
#   kubectl -n cotrain delete pod cotrain-export
apiVersion: v1
kind: Pod
metadata:
  name: cotrain-export
  namespace: cotrain
  labels:
    app.kubernetes.io/name: cotrain-export
    app.kubernetes.io/part-of: cotrain
spec:
  restartPolicy: Never
  activeDeadlineSeconds: 3600
  automountServiceAccountToken: false
  securityContext:
    runAsNonRoot: true
    runAsUser: 10001
    runAsGroup: 10001
    fsGroup: 10001
    seccompProfile:
      type: RuntimeDefault
  containers:
    - name: export
      image: cotrain:latest
      imagePullPolicy: IfNotPresent
      command: ["/bin/sh", "-c"]
      args:
        - >-
          cotrain export --checkpoint /var/lib/cotrain/run --out-dir /var/lib/cotrain/run/export-manual
          && touch /tmp/ready && exec sleep 3600
      readinessProbe:
        exec:
          command: ["test", "-e", "/tmp/ready"]
        periodSeconds: 2
      resources:
        requests:
          cpu: "1"
          memory: 1Gi
        limits:
          cpu: "2"
          memory: 4Gi
      securityContext:
        allowPrivilegeEscalation: false
        readOnlyRootFilesystem: true
        capabilities:
          drop: ["ALL"]
      volumeMounts:
        - name: run
          mountPath: /var/lib/cotrain/run
        - name: tmp
          mountPath: /tmp
  volumes:
    - name: run
      persistentVolumeClaim:
        claimName: run-cotrain-learner-0
    - name: tmp
      emptyDir: {}
