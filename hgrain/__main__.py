from hgrain.cli import main

raise SystemExit(main())
