# The documentation site: `make docs` (mkdocs build --strict → site/), `mkdocs serve` to preview.
# API pages are docs/api/<module>.md (one `::: module` each); tests/test_docs_site.py checks
# that every public module has one and that every page below exists.
site_name: formationlab
site_description: Decentralized formation control of multi-robot teams — laws, planner, simulator, analysis
copyright: MIT licence
strict: true

theme:
  name: material
  language: en
  features:
    - navigation.tabs
    - navigation.tabs.sticky
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - navigation.footer
    - navigation.tracking
    - toc.follow
    - search.suggest
    - search.highlight
    - search.share
    - content.code.copy
    - content.code.annotate
    - content.tooltips
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      primary: indigo
      accent: indigo
      toggle:
        icon: material/weather-night
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      primary: indigo
      accent: indigo
      toggle:
        icon: material/weather-sunny
        name: Light mode
  icon:
    logo: material/robot-outline

validation:
  nav:
    omitted_files: warn  # a page in docs/ but not in the nav is an error under --strict
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

hooks:
  - scripts/mkdocs_hooks.py  # docs/cli.md's command reference, read from the typer app

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
      line_spans: __span
      pygments_lang_class: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      check_paths: true
  - pymdownx.superfences
  - pymdownx.tabbed:
      alternate_style: true

plugins:
  - search
  - autorefs:
      strip_title_tags: true  # a link's tooltip is its target's plain name
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - scripts/griffe_sphinx_roles.py:SphinxRoles  # :func:`x` roles become links
            docstring_style: numpy
            docstring_section_style: table
            show_root_heading: true
            show_root_full_path: true
            show_root_members_full_path: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            show_source: false
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: true
            filters: ["!^_"]
            heading_level: 1
            summary: true

nav:
  - Getting started:
      - index.md
      - The command line: cli.md
  - Guides:
      - Control laws: laws.md
      - Robot models: models.md
      - Formation shapes: formations.md
      - Planning from a goal: planning.md
      - Behaviours: behaviours.md
      - Live dashboard: dashboard.md
      - Why a setting oscillates: analysis.md
      - Sweeps and Monte Carlo: sweeps.md
      - Robot failures and joins: failures.md
      - Foxglove and MCAP: foxglove.md
      - Reinforcement learning envs: envs.md
  - Reference:
      - Scenario files: scenarios.md
      - Architecture: architecture.md
      - Benchmarks: benchmarks.md
  - API reference:
      - api/index.md
      - formationlab: api/formationlab.md
      - Scenarios and compilation:
          - formationlab.scenario: api/formationlab.scenario.md
          - formationlab.catalogue: api/formationlab.catalogue.md
          - formationlab.compiled: api/formationlab.compiled.md
          - formationlab.errors: api/formationlab.errors.md
          - formationlab.yamlio: api/formationlab.yamlio.md
          - formationlab.schema_docs: api/formationlab.schema_docs.md
          - formationlab.registry: api/formationlab.registry.md
      - Simulation:
          - formationlab.simulation: api/formationlab.simulation.md
          - formationlab.engine: api/formationlab.engine.md
          - formationlab.lanes: api/formationlab.lanes.md
          - formationlab.solo: api/formationlab.solo.md
          - formationlab.limit_kernel: api/formationlab.limit_kernel.md
          - formationlab.layout: api/formationlab.layout.md
          - formationlab.rng: api/formationlab.rng.md
          - formationlab.session: api/formationlab.session.md
      - Team and world:
          - formationlab.formations: api/formationlab.formations.md
          - formationlab.comms: api/formationlab.comms.md
          - formationlab.planning: api/formationlab.planning.md
          - formationlab.autoplan: api/formationlab.autoplan.md
          - formationlab.world: api/formationlab.world.md
          - formationlab.failures: api/formationlab.failures.md
      - Control laws:
          - formationlab.laws: api/formationlab.laws.md
          - formationlab.laws.base: api/formationlab.laws.base.md
          - formationlab.laws.coupled: api/formationlab.laws.coupled.md
          - formationlab.laws.passivity: api/formationlab.laws.passivity.md
          - formationlab.laws.saturated: api/formationlab.laws.saturated.md
      - Robot models:
          - formationlab.models: api/formationlab.models.md
          - formationlab.models.base: api/formationlab.models.base.md
          - formationlab.models.unicycle: api/formationlab.models.unicycle.md
          - formationlab.models.diff_drive: api/formationlab.models.diff_drive.md
          - formationlab.models.double_integrator: api/formationlab.models.double_integrator.md
      - Reference motion:
          - formationlab.reference: api/formationlab.reference.md
          - formationlab.reference.base: api/formationlab.reference.base.md
          - formationlab.reference.primitives: api/formationlab.reference.primitives.md
          - formationlab.reference.motions: api/formationlab.reference.motions.md
          - formationlab.reference.phases: api/formationlab.reference.phases.md
          - formationlab.reference.geometry: api/formationlab.reference.geometry.md
          - formationlab.reference.profiles: api/formationlab.reference.profiles.md
          - formationlab.reference.schema: api/formationlab.reference.schema.md
      - Results and metrics:
          - formationlab.result: api/formationlab.result.md
          - formationlab.metrics: api/formationlab.metrics.md
          - formationlab.rundir: api/formationlab.rundir.md
          - formationlab.compare: api/formationlab.compare.md
          - formationlab.sweep: api/formationlab.sweep.md
          - formationlab.summaries: api/formationlab.summaries.md
          - formationlab.lane_metrics: api/formationlab.lane_metrics.md
      - Analysis:
          - formationlab.analysis: api/formationlab.analysis.md
          - formationlab.analysis.stability: api/formationlab.analysis.stability.md
          - formationlab.analysis.bounds: api/formationlab.analysis.bounds.md
          - formationlab.analysis.predict: api/formationlab.analysis.predict.md
          - formationlab.analysis.explain: api/formationlab.analysis.explain.md
          - formationlab.analysis.tune: api/formationlab.analysis.tune.md
          - formationlab.analysis.loss: api/formationlab.analysis.loss.md
          - formationlab.analysis.region: api/formationlab.analysis.region.md
          - formationlab.analysis.saturation: api/formationlab.analysis.saturation.md
          - formationlab.analysis.validate: api/formationlab.analysis.validate.md
      - The paper:
          - formationlab.paper: api/formationlab.paper.md
          - formationlab.claims: api/formationlab.claims.md
          - formationlab.reproduce: api/formationlab.reproduce.md
          - formationlab.bench: api/formationlab.bench.md
      - Plots and reports:
          - formationlab.viz: api/formationlab.viz.md
          - formationlab.viz.plots: api/formationlab.viz.plots.md
          - formationlab.viz.animation: api/formationlab.viz.animation.md
          - formationlab.viz.report: api/formationlab.viz.report.md
          - formationlab.viz.sweep_summary: api/formationlab.viz.sweep_summary.md
      - Foxglove and MCAP:
          - formationlab.foxglove: api/formationlab.foxglove.md
      - Reinforcement learning:
          - formationlab.envs: api/formationlab.envs.md
          - formationlab.envs.core: api/formationlab.envs.core.md
          - formationlab.envs.parallel: api/formationlab.envs.parallel.md
          - formationlab.envs.vector: api/formationlab.envs.vector.md
          - formationlab.envs.policy: api/formationlab.envs.policy.md
      - Dashboard and CLI:
          - formationlab.dashboard: api/formationlab.dashboard.md
          - formationlab.dashboard.app: api/formationlab.dashboard.app.md
          - formationlab.cli: api/formationlab.cli.md
