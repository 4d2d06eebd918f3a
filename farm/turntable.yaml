# Lama Layers lookdev turntable as an Open Job Description job (the format AWS Deadline Cloud runs).
#
#   openjd check farm/turntable.yaml
#   openjd run farm/turntable.yaml -p LamaRoot=$PWD -p Python=$PWD/.venv/bin/python \
#       -p Spec=scripts/examples/coated_gold.json -p OutputDir=out/turntables -p Frames=8 -p Chunks=2
#
# Step "Render": one task per chunk (--chunk I/N --no-finish); step "Finish": one task, after every
# chunk, that checks every frame and builds the MP4, contact sheet and sidecar (--finish-only; exit 3
# if a frame is missing or stale). Every frame records what made it, so a retried or re-submitted
# task renders only frames that are missing, broken or made with other settings.
# Relative PATH defaults are joined to this template's folder (OpenJD's rule).
specificationVersion: jobtemplate-2023-09
name: "Lama turntable: {{Param.Quality}}, {{Param.Frames}} frames in {{Param.Chunks}} chunks"
description: Lookdev turntable of a Lama Layers material spec (scripts/turntable.py).
parameterDefinitions:
  - name: LamaRoot
    type: PATH
    objectType: DIRECTORY
    dataFlow: NONE
    description: The Lama Layers checkout on the workers (holds scripts/turntable.py, addon/ and lab/).
  - name: Spec
    type: PATH
    objectType: FILE
    dataFlow: IN
    description: Material spec (the API's JSON form), e.g. scripts/examples/coated_gold.json.
  - name: OutputDir
    type: PATH
    objectType: DIRECTORY
    dataFlow: OUT
    default: out
    description: Output folder (one sub-folder per material). Relative defaults are joined to this template's folder.
  - name: Python
    type: STRING
    default: python
    description: >-
      The command that runs Python with bpy (the bpy module's Python, e.g. /opt/lama/.venv/bin/python).
      For a Blender binary, point it at a wrapper running: blender -b --python-exit-code 1 -P "$1" -- "${@:2}"
  - name: Quality
    type: STRING
    allowedValues: [preview, final]
    default: preview
    description: "preview: 256x256, 16 samples; final: 1024x1024, 256 samples."
  - name: Frames
    type: INT
    default: 24
    minValue: 1
    maxValue: 10000
    description: Frames in a full 360 degree spin.
  - name: Chunks
    type: INT
    default: 4
    minValue: 1
    maxValue: 10000
    description: Render tasks; each renders a contiguous part of the spin (at most Frames).
  - name: Resolution
    type: STRING
    default: ""
    description: N or WxH (even sizes); empty for the quality's.
  - name: Samples
    type: STRING
    default: ""
    description: Samples per pixel; empty for the quality's.
  - name: Hdri
    type: STRING
    default: ""
    description: A Blender studio light (city, courtyard, forest, interior, night, studio, sunrise, sunset) or an EXR/HDR path on the workers; empty for the gradient stage and its key light.
  - name: Engine
    type: STRING
    allowedValues: [cycles, eevee]
    default: cycles
  - name: Device
    type: STRING
    allowedValues: [cpu, gpu, auto]
    default: cpu
    description: "Cycles device: cpu (exact OSL), gpu (refused without one; OptiX runs OSL, other GPUs the native implementation), auto."
  - name: HdriRotation
    type: STRING
    default: ""
    description: Degrees to turn the HDRI (counter-clockwise from above); empty for 0.
  - name: HdriStrength
    type: STRING
    default: ""
    description: HDRI intensity; empty for 1.
  - name: Blend
    type: PATH
    objectType: FILE
    dataFlow: IN
    default: ""
    description: A .blend holding the asset (Object) and/or a camera (Camera); empty for none.
  - name: Object
    type: STRING
    default: ""
    description: The object of Blend to put the material on; empty for the shader ball.
  - name: Camera
    type: STRING
    default: ""
    description: A camera of Blend, or elevation=DEG,focal=MM,distance=M; empty for the stage camera.
  - name: LightSpin
    type: STRING
    allowedValues: ["no", "yes"]
    default: "no"
    description: Also render the light spin (subject still, key light and environment turning).
  - name: Passes
    type: STRING
    allowedValues: ["no", "yes"]
    default: "no"
    description: Also write a multilayer EXR of Cycles' light passes per frame; the sheet shows a row per pass.
  - name: Exr
    type: STRING
    allowedValues: ["no", "yes"]
    default: "no"
    description: Keep linear float EXR frames beside the PNGs.
steps:
  - name: Render
    parameterSpace:
      taskParameterDefinitions:
        - name: Chunk
          type: INT
          range: "1-{{Param.Chunks}}"
    script:
      actions:
        onRun:
          command: "{{Param.Python}}"
          args:
            - "{{Param.LamaRoot}}/scripts/turntable.py"
            - "--spec"
            - "{{Param.Spec}}"
            - "--out"
            - "{{Param.OutputDir}}"
            - "--quality"
            - "{{Param.Quality}}"
            - "--frames"
            - "{{Param.Frames}}"
            - "--resolution={{Param.Resolution}}"
            - "--samples={{Param.Samples}}"
            - "--hdri={{Param.Hdri}}"
            - "--hdri-rotation={{Param.HdriRotation}}"
            - "--hdri-strength={{Param.HdriStrength}}"
            - "--blend={{Param.Blend}}"
            - "--object={{Param.Object}}"
            - "--camera={{Param.Camera}}"
            - "--light-spin={{Param.LightSpin}}"
            - "--passes={{Param.Passes}}"
            - "--exr={{Param.Exr}}"
            - "--engine"
            - "{{Param.Engine}}"
            - "--device"
            - "{{Param.Device}}"
            - "--chunk"
            - "{{Task.Param.Chunk}}/{{Param.Chunks}}"
            - "--no-finish"
  - name: Finish
    dependencies:
      - dependsOn: Render
    script:
      actions:
        onRun:
          command: "{{Param.Python}}"
          args:
            - "{{Param.LamaRoot}}/scripts/turntable.py"
            - "--spec"
            - "{{Param.Spec}}"
            - "--out"
            - "{{Param.OutputDir}}"
            - "--quality"
            - "{{Param.Quality}}"
            - "--frames"
            - "{{Param.Frames}}"
            - "--resolution={{Param.Resolution}}"
            - "--samples={{Param.Samples}}"
            - "--hdri={{Param.Hdri}}"
            - "--hdri-rotation={{Param.HdriRotation}}"
            - "--hdri-strength={{Param.HdriStrength}}"
            - "--blend={{Param.Blend}}"
            - "--object={{Param.Object}}"
            - "--camera={{Param.Camera}}"
            - "--light-spin={{Param.LightSpin}}"
            - "--passes={{Param.Passes}}"
            - "--exr={{Param.Exr}}"
            - "--engine"
            - "{{Param.Engine}}"
            - "--device"
            - "{{Param.Device}}"
            - "--finish-only"
