global:
  scrape_interval: 5s
scrape_configs:
  - job_name: keygrasp
    metrics_path: /metrics
    static_configs:
      - targets: ["keygrasp:8080"]
