# An Open Job Description job (the format of AWS Deadline Cloud) for nulltrack: a pilot per
# frame learns the majorant, each frame's passes are split into Parts partial renders that
# load it, and a merge per frame combines them into the frame's image. Run here with
# scripts/farm/openjd.sh; on a farm, point Nulltrack, Scene and OutDir at shared storage.
specificationVersion: 'jobtemplate-2023-09'
name: nulltrack render
parameterDefinitions:
- name: Nulltrack
  type: STRING
  description: the nulltrack binary
  default: nulltrack
- name: Scene
  type: STRING
  description: the scene file (its vdb files may name a sequence, e.g. smoke_####.vdb)
- name: OutDir
  type: STRING
  description: where the pilots, partials and frames go (shared by every worker)
- name: Frames
  type: STRING
  description: the frame range, e.g. 1-48 (1-1 for a scene without a sequence)
  default: '1-1'
- name: Parts
  type: INT
  description: partial renders per frame
  default: 4
  minValue: 1
- name: RenderArgs
  type: STRING
  description: more render flags for every task (e.g. --res 640x360 --spp 64 --pass-spp 4)
  default: ''
steps:
- name: Pilot
  parameterSpace:
    taskParameterDefinitions:
    - name: Frame
      type: INT
      range: '{{Param.Frames}}'
  script:
    embeddedFiles:
    - name: run
      type: TEXT
      runnable: true
      data: |
        #!/usr/bin/env bash
        set -euo pipefail
        frame={{Task.Param.Frame}}
        seq=()
        if grep -qE '#|\{frame' '{{Param.Scene}}'; then seq=(--frame "$frame"); fi
        mkdir -p '{{Param.OutDir}}'
        '{{Param.Nulltrack}}' learn '{{Param.Scene}}' "${seq[@]}" \
          -o "{{Param.OutDir}}/pilot_$(printf %04d "$frame").ntmaj"
    actions:
      onRun:
        command: '{{Task.File.run}}'
- name: Render
  dependencies:
  - dependsOn: Pilot
  parameterSpace:
    taskParameterDefinitions:
    - name: Frame
      type: INT
      range: '{{Param.Frames}}'
    - name: Part
      type: INT
      range: '1-{{Param.Parts}}'
  script:
    embeddedFiles:
    - name: run
      type: TEXT
      runnable: true
      data: |
        #!/usr/bin/env bash
        set -euo pipefail
        frame={{Task.Param.Frame}}; part={{Task.Param.Part}}
        f=$(printf %04d "$frame")
        seq=(); name="part_${part}_$f.exr"
        if grep -qE '#|\{frame' '{{Param.Scene}}'; then
          seq=(--frames "$frame-$frame"); name="part_${part}_####.exr"
        fi
        # --part K/N: the K-th of N contiguous shares of the render's passes.
        '{{Param.Nulltrack}}' render '{{Param.Scene}}' {{Param.RenderArgs}} "${seq[@]}" \
          --majorant "{{Param.OutDir}}/pilot_$f.ntmaj" --part "$part/{{Param.Parts}}" --no-png \
          -o "{{Param.OutDir}}/$name"
    actions:
      onRun:
        command: '{{Task.File.run}}'
- name: Merge
  dependencies:
  - dependsOn: Render
  parameterSpace:
    taskParameterDefinitions:
    - name: Frame
      type: INT
      range: '{{Param.Frames}}'
  script:
    embeddedFiles:
    - name: run
      type: TEXT
      runnable: true
      data: |
        #!/usr/bin/env bash
        set -euo pipefail
        f=$(printf %04d {{Task.Param.Frame}})
        '{{Param.Nulltrack}}' merge "{{Param.OutDir}}"/part_*_"$f".exr \
          -o "{{Param.OutDir}}/frame_$f.exr" --majorant-out "{{Param.OutDir}}/learned_$f.ntmaj"
    actions:
      onRun:
        command: '{{Task.File.run}}'
