from focusnav.cli import main

raise SystemExit(main())
