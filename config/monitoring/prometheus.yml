# Prometheus scrape config for an ftc rig: `ftcctl metrics --rig NAME` on its default address.
# Start it next to the rig (e.g. as the ftc-metrics@NAME service), then:
#   prometheus --config.file=config/monitoring/prometheus.yml
# Every series carries the `rig` label; run one `ftcctl metrics` per rig, each on its own port
# (`--listen 127.0.0.1:9465`, …), and list them all under targets.
global:
  scrape_interval: 1s      # the rig's figures change every cycle; 1 s is cheap (two requests)
  scrape_timeout: 900ms    # a scrape waits at most 500 ms for each of the rig's two answers

scrape_configs:
  - job_name: ftc
    metrics_path: /metrics
    static_configs:
      - targets: ["127.0.0.1:9464"]
