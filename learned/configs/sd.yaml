# The name the shipped default run was started with (`navkit train pathrl --config sd`):
# identical to default.yaml.
base: default
