# openapi-python-client's configuration for this document: it reads JSON and
# application/octet-stream bodies only, so the HDF5 snapshot download (`format: binary`)
# is read as bytes. Used by .ci/client-check.
content_type_overrides:
  application/x-hdf5: application/octet-stream
post_hooks: []
