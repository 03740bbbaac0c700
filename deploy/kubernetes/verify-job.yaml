# After generate-indexed-job.yaml has completed: checks every shard of /data/dataset against its sidecar and
# that none is missing, then writes /data/dataset/manifest.json. Its log says what is wrong when it fails.
#
#   kubectl apply -f deploy/kubernetes/verify-job.yaml
#   kubectl wait --for=condition=complete --timeout=1h job/bodyscan-verify; kubectl logs job/bodyscan-verify
apiVersion: batch/v1
kind: Job
metadata:
  name: bodyscan-verify
  labels:
    app.kubernetes.io/name: bodyscan
    app.kubernetes.io/component: verify
spec:
  # A failed check is an answer, not something to retry.
  backoffLimit: 0
  # Deleted a week after it ends, with its pod and log.
  ttlSecondsAfterFinished: 604800
  template:
    metadata:
      labels:
        app.kubernetes.io/name: bodyscan
        app.kubernetes.io/component: verify
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 1000
        runAsGroup: 1000
        fsGroup: 1000
      containers:
        - name: verify
          # The same image as the generate Job's.
          image: registry.example.com/bodyscan:latest
          command: [bodyscan]
          args: [dataset, verify, /data/dataset]
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: bodyscan-data
