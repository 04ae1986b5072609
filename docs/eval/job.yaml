# A Kubernetes indexed Job that flies a folder of arenas, one shard per completion index.
# `air eval run --shards 8` reads its index from JOB_COMPLETION_INDEX, which an Indexed Job
# sets in every pod. The image holds the built `air` (and libonnxruntime); the volume holds
# cases/ (from `air eval gen`) and receives results/.
# An x86-64 `air` targets x86-64-v3 (.cargo/config.toml); for nodes without AVX2, build it
# with CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS='-C target-cpu=x86-64'.
#
#   kubectl apply -f docs/eval/job.yaml
#   air eval report results/*.jsonl --out docs/eval/report
apiVersion: batch/v1
kind: Job
metadata:
  name: ibvs-eval
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: eval
          image: ibvs-drone:latest
          workingDir: /work
          command: ["/bin/sh", "-c"]
          args:
            - >-
              mkdir -p results &&
              air eval run cases/ --shards 8 --out results/avoidance-$JOB_COMPLETION_INDEX.jsonl &&
              air eval run cases/ --shards 8 --no-avoidance --out results/ibvs-only-$JOB_COMPLETION_INDEX.jsonl
          resources:
            requests: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: ibvs-eval }
