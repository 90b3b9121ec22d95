from certgen.cli.app import main

# guarded: the fork server of the background workers (the rule search beside the comparisons) imports this module
# as __mp_main__
if __name__ == "__main__":
    main()
