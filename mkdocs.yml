site_name: liquefy
site_description: Discrete element method for sand - sample preparation, triaxial and cyclic tests, fabric, and a calibration loop
docs_dir: docs
site_dir: site
theme:
  name: mkdocs
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Using it:
      - First run: first_run.md
      - Running and outputs: running.md
      - Config files and units: config.md
      - Config keys: config_keys.md
      - Python API: api.md
      - Data: data.md
  - The model:
      - Test kinds: test_kinds.md
      - Contact model: contact_model.md
      - Adding an effect: effects.md
      - Sample preparation: preparation.md
  - Calibration loop:
      - The loop: loop.md
      - Statistics: loop_statistics.md
      - Error rates: loop_error_rates.md
      - Reliability: reliability.md
      - Running on a cluster: cluster.md
      - Studies: studies.md
  - Results:
      - Cyclic liquefaction (Fig. 6): cyclic.md
      - Fabric along a test: fabric.md
      - Drained triaxial (Fig. 4): fig4.md
      - Fig. 4 error table: fig4_kfs_errors.md
      - Limit void ratios: triaxial.md
      - Undrained triaxial: undrained.md
      - Undrained error tables: undrained_kfs_errors.md
      - Loop demonstrations: loop_demos.md
      - Parameter identification: identification.md
      - Data from another code (YADE): yade_loop.md
  - Performance: performance.md
  - Validation: validation.md
  - Reproducibility: reproducibility.md
  - Developing: developer.md
