"""Model data of cspine-pin (xacro, anatomy YAML, meshes), installed as ``cspine_pin.data``."""
