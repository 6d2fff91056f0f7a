# The documentation site: `mkdocs serve` (preview), `mkdocs build --strict --site-dir DIR`
# (.ci/run; a warning is an error). Needs the docs extra: pip install -e ".[docs]".
# A new page: add docs/<name>.md to nav below (tests/test_docs.py checks that every page
# is listed; MkDocs itself warns about an omitted one, an error under --strict).
site_name: rowbot-env
site_description: Gymnasium environments, paper baseline controllers and SB3 agents for trajectory tracking by differential-drive field robots
docs_dir: docs
site_dir: build/site
theme:
  name: material
  features:
    - navigation.sections
    - toc.follow
    - content.code.copy
nav:
  - Home: index.md
  - Environments: environments.md
  - Invariant observation (-v1): invariant_observation.md
  - Levels (payload, speed, GNSS outages): levels.md
  - Herbicide: herbicide.md
  - Baselines: controllers.md
  - Identification: identification.md
  - Study results: study.md
  - Study details: comparison.md
  - Learned agents: learned_agents.md
  - Vector env and SB3: vector.md
  - Distributed runs: distributed.md
  - Throughput: throughput.md
  - Development: development.md
  - API:
      - rowbot_env: api/rowbot_env.md
      - rowbot_baselines: api/rowbot_baselines.md
      - rowbot_agents: api/rowbot_agents.md
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # the docstrings document related arguments together ("k_1, k_2: ...") and
            # give types in the signatures only
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
