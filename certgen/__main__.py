from certgen.cli.app import main

main()
