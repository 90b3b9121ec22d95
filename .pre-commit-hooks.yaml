# pre-commit hook: certify the specs a commit touches (https://pre-commit.com).
# In a project's .pre-commit-config.yaml:
#   - repo: <this repository>
#     rev: <tag>
#     hooks: [{id: certgen-validate}]
# Override `files` there if your specs live elsewhere; `args` can add e.g. --points 2000.
- id: certgen-validate
  name: certgen validate
  description: Analyze changed certgen specs; fails on spec errors, numerical failures and lost certificates.
  entry: certgen validate
  language: python
  files: (^|/)specs/.*\.ya?ml$
  types: [file]
  pass_filenames: true
  require_serial: true
