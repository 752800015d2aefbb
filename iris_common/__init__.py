"""What both packages (iris_vision and the landmark library) share, and nothing else: outputs
written safely (files), YAML configs with overrides (config), and a robomimic-layout file's error
type and demo order (hdf5). It imports neither package."""
