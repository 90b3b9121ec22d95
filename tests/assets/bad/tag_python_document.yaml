!!python/object/apply:os.system
args: ['touch pwned']
