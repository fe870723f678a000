from frontend.scene.service import main

main()
