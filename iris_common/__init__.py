"""What both packages (iris_vision and the landmark library) share, and nothing else: outputs
written safely (files), YAML configs with overrides (config), a robomimic-layout file's error
type and demo order (hdf5), and the training precision a machine should use (precision). It
imports neither package."""
