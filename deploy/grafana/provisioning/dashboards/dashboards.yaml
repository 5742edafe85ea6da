# Loads every dashboard JSON under /etc/grafana/dashboards (deploy/grafana/dashboards/).
apiVersion: 1

providers:
  - name: cgps
    folder: CGPS
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 30
    options:
      path: /etc/grafana/dashboards
      foldersFromFilesStructure: false
