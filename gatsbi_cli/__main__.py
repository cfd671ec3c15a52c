from gatsbi_cli.cli.main import main

main()
