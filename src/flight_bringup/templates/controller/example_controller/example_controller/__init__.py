"""example_controller: a controller plug-in of the flight stack, made from its template
(``flight-new-controller``); docs/adding_a_controller.md in the stack says what each file is for."""
