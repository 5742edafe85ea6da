apiVersion: v1
kind: Namespace
metadata:
  name: cgps-dev
