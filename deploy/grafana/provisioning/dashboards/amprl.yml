# Grafana dashboard provisioning: loads every dashboard JSON mounted at /var/lib/grafana/dashboards
# (docker-compose.yml mounts deploy/grafana/dashboards there), so the amprl dashboard needs no clicks.
apiVersion: 1
providers:
  - name: amprl
    folder: amprl
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 30
    options:
      path: /var/lib/grafana/dashboards
      foldersFromFilesStructure: false
