# cotrain on Kubernetes: one learner (StatefulSet, 1 replica, persistent run dir), N actors
# (Deployment, replicas = number of actors), the config as a ConfigMap, token and TLS as Secrets.
#   kubectl apply -k docker/k8s
# Secrets are generated from docker/k8s/secrets/{token,tls.crt,tls.key,ca.crt} (not in git; see
# secrets/README.md and docs/cluster.md). Set the image with
#   (cd docker/k8s && kustomize edit set image cotrain=REGISTRY/cotrain:TAG)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: cotrain
labels:
  - pairs:
      app.kubernetes.io/part-of: cotrain
resources:
  - namespace.yaml
  - configmap.yaml
  - learner-service.yaml
  - learner-statefulset.yaml
  - actor-deployment.yaml
  - networkpolicy.yaml
images:
  - name: cotrain
    newName: cotrain
    newTag: latest
generatorOptions:
  # Stable names, so Secrets made by hand with `kubectl create secret` work the same way.
  disableNameSuffixHash: true
secretGenerator:
  - name: cotrain-token
    files:
      - token=secrets/token
  - name: cotrain-learner-tls
    type: kubernetes.io/tls
    files:
      - tls.crt=secrets/tls.crt
      - tls.key=secrets/tls.key
  - name: cotrain-ca
    files:
      - ca.crt=secrets/ca.crt
