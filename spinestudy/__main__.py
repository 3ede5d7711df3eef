from spinestudy.cli import main

main()
