from certgen.cli.app import main

# guarded: a spawned worker (the rule search beside the comparisons) imports this module as __mp_main__
if __name__ == "__main__":
    main()
