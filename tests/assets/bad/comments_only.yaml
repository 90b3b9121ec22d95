# a spec that was never written
# certgen: 1
