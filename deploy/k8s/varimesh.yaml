# kubectl apply -f deploy/k8s/varimesh.yaml
# Tokens: kubectl create secret generic varimesh-tokens --from-file=tokens=./tokens.txt
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: varimesh-data
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: varimesh
spec:
  replicas: 1  # one writer per data volume (SQLite)
  strategy:
    type: Recreate
  selector:
    matchLabels: {app: varimesh}
  template:
    metadata:
      labels: {app: varimesh}
    spec:
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsUser: 10001
        runAsNonRoot: true
        fsGroup: 10001
      containers:
        - name: varimeshd
          image: varimesh:latest  # built with deploy/Dockerfile; push it to your registry
          imagePullPolicy: IfNotPresent
          args: ["--bind", "0.0.0.0", "--port", "8080", "--data-dir", "/var/lib/varimesh",
                 "--tokens-file", "/etc/varimesh/tokens", "--drain-seconds", "30"]
          env:
            - {name: VARIMESH_WORKERS, value: "2"}
          ports:
            - {containerPort: 8080, name: http}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 15
            failureThreshold: 4
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {memory: 20Gi}
          volumeMounts:
            - {name: data, mountPath: /var/lib/varimesh}
            - {name: tokens, mountPath: /etc/varimesh, readOnly: true}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: varimesh-data}
        - name: tokens
          secret: {secretName: varimesh-tokens}
---
apiVersion: v1
kind: Service
metadata:
  name: varimesh
spec:
  selector: {app: varimesh}
  ports:
    - {name: http, port: 8080, targetPort: http}
