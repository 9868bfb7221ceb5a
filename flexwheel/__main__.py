from flexwheel.cli import main

raise SystemExit(main())
