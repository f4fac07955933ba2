# A sharded rotorsweep scan as a Kubernetes Indexed Job: one pod per shard, the shard index
# from JOB_COMPLETION_INDEX (set by Kubernetes), the shard count given with --shard-count and
# equal to `completions`. Shards write /data/scan/shard-IIII-of-NNNN on a shared volume; a
# pod restarted after eviction resumes its shard (--resume). Kubernetes sends SIGTERM on
# eviction: rotorsweep stops at the next tile boundary within terminationGracePeriodSeconds.
# When the Job completes, run the merge (second manifest below, or by hand):
#   rotorsweep merge /data/scan/shard-*-of-0016 --out /data/scan/merged
apiVersion: batch/v1
kind: Job
metadata:
  name: rotorsweep-omega-k
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 300
      containers:
        - name: scan
          image: registry.example.org/rotorsweep:latest   # an image with the rotorsweep binary
          command: ["/bin/sh", "-c"]
          args:
            - |
              d=/data/scan/shard-$(printf %04d "$JOB_COMPLETION_INDEX")-of-0016
              if [ -f "$d/manifest.json" ]; then exec rotorsweep scan --resume "$d"; fi
              exec rotorsweep scan --axis omega=0.05:5:1024 --axis k=0:5:1024 --set mu=0.2 \
                --shard-count 16 --out /data/scan
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: rotorsweep-data }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: rotorsweep-omega-k-merge
spec:
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: merge
          image: registry.example.org/rotorsweep:latest
          command: ["/bin/sh", "-c", "rotorsweep merge /data/scan/shard-*-of-0016 --out /data/scan/merged"]
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: rotorsweep-data }
