# Lama Layers comparison set (the main job) as an Open Job Description job (the format AWS Deadline Cloud runs).
#
#   openjd check farm/comparison.yaml
#   openjd run farm/comparison.yaml -p LamaRoot=$PWD -p Python=$PWD/.venv/bin/python \
#       -p Quality=ci -p Output=$PWD/out/comparison_ci -p CacheDir=$PWD/build/truth_cache -p TruthTasks=15 -p ModeTasks=5
#
# Step "Truth": one task per share of the truth renders (--step truth --chunk I/N): each case has a task
# per truth seed and one for the truth's speed/accuracy curve, so TruthTasks = 3 x cases gives one render
# job per task (45 for the whole set; a share beyond the last task does nothing). Each task fills the
# truth cache (CacheDir: shared by every task; writes are atomic, so tasks on several machines fill it at
# once) or finds its truths there. Step "Modes": one task per share of the cases (ModeTasks = cases: 15),
# every mode and the Principled peer on every backend against the cached truth, each case's images and
# part into Output. Step "Merge": one task that builds metrics.json, the contact sheets, report.md and
# trade.png from the parts (it refuses parts made with other settings).
# Relative PATH defaults are joined to this template's folder (OpenJD's rule).
specificationVersion: jobtemplate-2023-09
name: "Lama comparison set: {{Param.Quality}}, backends {{Param.Backend}}"
description: The Weidlich-Wilkie comparison set against the geometric ground truth (scripts/comparison_set.py).
parameterDefinitions:
  - name: LamaRoot
    type: PATH
    objectType: DIRECTORY
    dataFlow: NONE
    description: The Lama Layers checkout on the workers (holds scripts/comparison_set.py, addon/ and lab/).
  - name: Python
    type: STRING
    default: python
    description: >-
      The command that runs Python with bpy and the lab's packages (e.g. /opt/lama/.venv/bin/python, what
      `make venv` makes). For a Blender binary, point it at a wrapper running:
      blender -b --python-exit-code 1 -P "$1" -- "${@:2}"
  - name: Output
    type: PATH
    objectType: DIRECTORY
    dataFlow: OUT
    default: out/comparison
    description: Output folder (report.md, metrics.json, sheets, trade.png, parts/). Relative defaults are joined to this template's folder.
  - name: CacheDir
    type: PATH
    objectType: DIRECTORY
    dataFlow: INOUT
    default: out/truth_cache
    description: Truth cache every task reads and the truth tasks fill (shared storage, or a job attachment the steps pass on).
  - name: Quality
    type: STRING
    allowedValues: [ci, preview, final]
    default: preview
    description: "ci: 24 px, one case per set; preview: 64 px, truth 1024 spp x 2 seeds; final: 128 px, truth 8192 spp x 2 seeds."
  - name: Sets
    type: STRING
    default: "ior,thickness,rough_coat,bumpy_base,surface_types"
    description: Comma-separated sets.
  - name: CasesPerSet
    type: STRING
    default: "quality"
    description: "N: only the first N cases of each set; all; quality: the quality's (ci: 1, else all)."
  - name: Modes
    type: STRING
    default: "FRESNEL_BLEND,ROUGH_COATING,SMOOTH_COATING,AUTO,PRINCIPLED_COAT"
    description: Comma-separated layering modes (and PRINCIPLED_COAT, the peer); the truth is always rendered.
  - name: Backend
    type: STRING
    default: "osl,native"
    description: "What renders the modes: comma-separated of osl (Cycles OSL, exact), native (Cycles SVM), eevee; or all."
  - name: Samples
    type: STRING
    default: ""
    description: Samples per mode render; empty for the quality's.
  - name: TruthSamples
    type: STRING
    default: ""
    description: Samples per truth seed; empty for the quality's.
  - name: Resolution
    type: STRING
    default: ""
    description: Square image size in pixels; empty for the quality's.
  - name: TruthTasks
    type: INT
    default: 45
    minValue: 1
    maxValue: 10000
    description: Tasks of the truth step (3 per case is one truth render job each).
  - name: ModeTasks
    type: INT
    default: 15
    minValue: 1
    maxValue: 10000
    description: Tasks of the mode step (one per case at most is useful).
steps:
  - name: Truth
    parameterSpace:
      taskParameterDefinitions:
        - name: Chunk
          type: INT
          range: "1-{{Param.TruthTasks}}"
    script:
      actions:
        onRun:
          command: "{{Param.Python}}"
          args:
            - "{{Param.LamaRoot}}/scripts/comparison_set.py"
            - "--step"
            - "truth"
            - "--chunk"
            - "{{Task.Param.Chunk}}/{{Param.TruthTasks}}"
            - "--quality"
            - "{{Param.Quality}}"
            - "--sets={{Param.Sets}}"
            - "--cases-per-set={{Param.CasesPerSet}}"
            - "--modes={{Param.Modes}}"
            - "--backend={{Param.Backend}}"
            - "--samples={{Param.Samples}}"
            - "--truth-samples={{Param.TruthSamples}}"
            - "--resolution={{Param.Resolution}}"
            - "--out"
            - "{{Param.Output}}"
            - "--cache-dir"
            - "{{Param.CacheDir}}"
  - name: Modes
    dependencies:
      - dependsOn: Truth
    parameterSpace:
      taskParameterDefinitions:
        - name: Chunk
          type: INT
          range: "1-{{Param.ModeTasks}}"
    script:
      actions:
        onRun:
          command: "{{Param.Python}}"
          args:
            - "{{Param.LamaRoot}}/scripts/comparison_set.py"
            - "--step"
            - "modes"
            - "--chunk"
            - "{{Task.Param.Chunk}}/{{Param.ModeTasks}}"
            - "--quality"
            - "{{Param.Quality}}"
            - "--sets={{Param.Sets}}"
            - "--cases-per-set={{Param.CasesPerSet}}"
            - "--modes={{Param.Modes}}"
            - "--backend={{Param.Backend}}"
            - "--samples={{Param.Samples}}"
            - "--truth-samples={{Param.TruthSamples}}"
            - "--resolution={{Param.Resolution}}"
            - "--out"
            - "{{Param.Output}}"
            - "--cache-dir"
            - "{{Param.CacheDir}}"
  - name: Merge
    dependencies:
      - dependsOn: Modes
    script:
      actions:
        onRun:
          command: "{{Param.Python}}"
          args:
            - "{{Param.LamaRoot}}/scripts/comparison_set.py"
            - "--step"
            - "merge"
            - "--quality"
            - "{{Param.Quality}}"
            - "--sets={{Param.Sets}}"
            - "--cases-per-set={{Param.CasesPerSet}}"
            - "--modes={{Param.Modes}}"
            - "--backend={{Param.Backend}}"
            - "--samples={{Param.Samples}}"
            - "--truth-samples={{Param.TruthSamples}}"
            - "--resolution={{Param.Resolution}}"
            - "--out"
            - "{{Param.Output}}"
            - "--cache-dir"
            - "{{Param.CacheDir}}"
