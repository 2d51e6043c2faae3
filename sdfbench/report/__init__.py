"""The HTML report (`html.build_report`) and the images it shows (`images`)."""
