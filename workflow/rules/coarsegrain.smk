# DEM dumps -> field table (fields.csv + fields.json, and the fields' values in every time
# block, fields_blocks.csv.gz; docs/contracts.md "Field table").


rule coarsegrain:
    input:
        manifest=f"{R}/cases/{{case}}/dem/manifest.json",
        case=f"{R}/cases/{{case}}/case.yaml",
    output:
        fields=f"{R}/cases/{{case}}/fields.csv",
        meta=f"{R}/cases/{{case}}/fields.json",
        blocks=f"{R}/cases/{{case}}/fields_blocks.csv.gz",
    log:
        f"{R}/logs/coarsegrain/{{case}}.log",
    benchmark:
        f"{R}/benchmarks/coarsegrain/{{case}}.tsv"
    conda:
        "../envs/pipeline.yaml"
    params:
        dumps=lambda wildcards: f"{case_dir(wildcards.case)}/dem/dumps",
        cg=coarse_graining,
        skip=skip_option,
    shell:
        "python -m coarsegrain profile {params.dumps} --case {input.case} "
        "--out {output.fields} --kernel {params.cg[kernel]} --width {params.cg[width]} "
        "--bins {params.cg[bins]}{params.skip} > {log} 2>&1"
