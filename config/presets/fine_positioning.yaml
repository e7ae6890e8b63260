# Fine-positioning preset: an alias of the defaults (config/limb.yaml), for command lines and
# launch files that name it. It sets nothing, so it always equals the defaults; the preset
# for long fast limb moves is presets/fast_moves.yaml.
/**:
  ros__parameters: {}
