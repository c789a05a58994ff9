apiVersion: 1
providers:
  - name: keygrasp
    folder: keygrasp
    type: file
    options:
      path: /var/lib/grafana/dashboards
