# No overrides: the default for the launch file's params_file argument.
/**:
  ros__parameters: {}
